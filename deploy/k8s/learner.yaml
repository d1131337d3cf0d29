# The learner: one replica (a StatefulSet: never two pods on one store),
# its store on the claim nudge-store (setup/volumes.yaml), always resuming
# from it. A headless Service names the pod (nudge-learner-0.
# nudge-learner-headless); the ClusterIP Service is what actors and policy
# servers dial (nudge-learner:50051, TLS with the nudge-learner-tls Secret
# and a token). Its PodDisruptionBudget is in pdb.yaml.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: nudge-learner
  namespace: nudge
  labels: &labels
    app.kubernetes.io/name: nudge-learner
    app.kubernetes.io/component: learner
    app.kubernetes.io/part-of: nudge
spec:
  replicas: 1
  serviceName: nudge-learner-headless
  selector:
    matchLabels:
      app.kubernetes.io/name: nudge-learner
  template:
    metadata:
      labels: *labels
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
        fsGroup: 65532
        seccompProfile:
          type: RuntimeDefault
      terminationGracePeriodSeconds: 30
      containers:
        - name: learner
          image: nudge:0.1.0
          imagePullPolicy: IfNotPresent
          args:
            - learner
            - --config=/jobs/job.toml
            - --listen=0.0.0.0:50051
            - --metrics-listen=0.0.0.0:9090
            - --resume
            - --tls-cert=/tls/tls.crt
            - --tls-key=/tls/tls.key
            - --token-file=/token/admin
            - --role-token=actor=/token/actor
            - --role-token=policy-server=/token/policy-server
            - --role-token=observer=/token/observer
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9090
          # The kubelet's own gRPC probe speaks no TLS: `nudge health` does
          # (127.0.0.1 is in the certificate `nudge certs` makes; health
          # needs no token). A resumed store can take a while to open: the
          # startup probe gives it 2 minutes before liveness counts.
          startupProbe:
            exec:
              command: ["/nudge", "health", "--server", "https://127.0.0.1:50051", "--tls-ca", "/ca/ca.pem"]
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            httpGet:
              path: /readyz
              port: metrics
            periodSeconds: 5
          livenessProbe:
            exec:
              command: ["/nudge", "health", "--server", "https://127.0.0.1:50051", "--tls-ca", "/ca/ca.pem"]
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: store
              mountPath: /data
            - name: job
              mountPath: /jobs
              readOnly: true
            - name: tls
              mountPath: /tls
              readOnly: true
            - name: token
              mountPath: /token
              readOnly: true
            - name: ca
              mountPath: /ca
              readOnly: true
            # A finetune job starts from its `victim`, read here.
            - name: victims
              mountPath: /victims
              readOnly: true
      volumes:
        - name: store
          persistentVolumeClaim:
            claimName: nudge-store
        - name: victims
          persistentVolumeClaim:
            claimName: nudge-victims
            readOnly: true
        - name: job
          configMap:
            name: nudge-job
        - name: tls
          secret:
            secretName: nudge-learner-tls
        # Every role's token: the server admits each for its role's calls.
        - name: token
          secret:
            secretName: nudge-tokens
        - name: ca
          configMap:
            name: nudge-ca
---
apiVersion: v1
kind: Service
metadata:
  name: nudge-learner-headless
  namespace: nudge
  labels:
    app.kubernetes.io/name: nudge-learner
    app.kubernetes.io/part-of: nudge
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: nudge-learner
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
---
apiVersion: v1
kind: Service
metadata:
  name: nudge-learner
  namespace: nudge
  labels:
    app.kubernetes.io/name: nudge-learner
    app.kubernetes.io/part-of: nudge
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: nudge-learner
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
    - name: metrics
      port: 9090
      targetPort: metrics
